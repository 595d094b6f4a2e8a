"""The shipped network weights (``*.pt``, each with its training log) and their records
(:mod:`~patriot.weights.records`: sha256, network, command, data, validation numbers)."""
