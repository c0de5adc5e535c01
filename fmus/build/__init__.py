"""The build of the FMUs' C, one module per job (:mod:`fmus` caches the results):

- :mod:`fmus.build.sources`: where the C files are, which go into what, the staleness digests;
- :mod:`fmus.build.codegen`: ``variables.h`` and ``variables.c`` from the variable table;
- :mod:`fmus.build.description`: ``modelDescription.xml`` (FMI 2.0, 3.0), ``buildDescription.xml``;
- :mod:`fmus.build.compiler`: the compiler driver (flags, FMI headers, platform names);
- :mod:`fmus.build.fmu`: the CablePlatform FMU (binary or source-only);
- :mod:`fmus.build.libraries`: ``libcablestatics``, ``libcabledynamics``, ``libcablekernels``.
"""
