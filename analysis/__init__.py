"""cablecam.analysis: what is done on models and results outside the loop. :mod:`analysis.design`
(observer design) and :mod:`analysis.study` (metrics, figures, reproduce, sweeps) are
independent of each other; the ``cablecam`` command line (:mod:`analysis.cli`) sits on top."""
