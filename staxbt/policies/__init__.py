"""Policies: DARSS, the baseline, the oracle, DAR and the ablations, behind one registry."""

from staxbt.policies.base import PolicyError, make_policy, parse_spec, policy_names

__all__ = ["PolicyError", "make_policy", "parse_spec", "policy_names"]
