"""Observer design: the Q filter, robust stability (eq. 12), the plant FMU linearized, the sampled
loop's eigenvalues and the ``dob-design`` report."""
