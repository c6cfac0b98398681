"""Jacobian methods of power p built on the extended SVD (thesis §3.5, §4.2)."""

from taskexp.kinematics.jacobian_methods import JacobianMethod, esvd

__all__ = ["JacobianMethod", "esvd"]
