"""The official geometry of PWC-Net: zero padding everywhere, images from 64 px (its 1/64 pyramid level)."""

from __future__ import annotations

from .official import OfficialRAFTGeometry

__all__ = ["OfficialPWCGeometry"]


class OfficialPWCGeometry(OfficialRAFTGeometry):
    """`OfficialRAFTGeometry`'s planar rules (zero padding, no seam) with PWC-Net's minimum size, 64 px.

    PWC-Net uses none of the cost-volume or upsampling operations of the RAFT geometry; what it takes
    from a geometry is `circular` (off) and `min_size` (its sixth pyramid level needs one row).
    """

    min_size = 64
