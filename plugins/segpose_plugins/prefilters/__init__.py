"""Built-in prefilters: ``none``, ``kalman``, ``butterworth``."""
