"""The stages a case of a multi-case study runs (in its worker), in their order."""
from __future__ import annotations

from gearhbm.study.stages import hbm, ni, subharmonics, verify_ni

PER_CASE = (hbm.STAGE, *ni.STAGES, verify_ni.STAGE, subharmonics.STAGE)
# What a case computed before the other per-case stages existed: its hash stays the case's own.
BASIC = ("hbm", "ni_up", "ni_down")
