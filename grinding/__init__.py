"""Hybrid position/force control with a compliant wrist for wall grinding.

An implementation on Drake of K. Mohy El Dine et al., "Hybrid Position/Force
Control with Compliant Wrist for Grinding", MUGV 2018.
"""

__version__ = "0.1.0"
