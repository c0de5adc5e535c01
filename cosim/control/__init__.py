"""Controllers and observers that run in the loop: the PD modified feed-forward controller
(eq. 10), the disturbance observer (eqs. 11-13) and the position estimate from the winches."""
