"""Built-in pose estimators: ``svd``, ``pct``, ``solidification``."""
