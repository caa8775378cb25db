"""potatodem: calibrate DEM parameters of cut seed potato tubers with LIGGGHTS."""

__version__ = "0.1.0"
