"""Reporters (kind ``reporter``), which only read the state: the cell through the constriction (squeeze.py)
and the capsule in shear (shear.py)."""
