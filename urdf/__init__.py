"""Data package: the shipped URDF robot descriptions (installed as ``aerialmanip.urdf``)."""
