"""The closed loop: the options schema, a loop assembled from its elements around the plant FMU,
the plant wrapper, and the export of a loop as SSP (elements as FMUs)."""
