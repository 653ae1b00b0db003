"""Numeric tolerances, each named once with the reason for its value."""

from __future__ import annotations

#: Relative tolerance of the contract's same-view test: two projections (and
#: sizes) that agree within this are the same camera. The contract fixes 1e-6;
#: float32 storage of the matrices in EXR headers rounds at ~6e-8, well inside.
SAME_VIEW_RTOL = 1e-6

#: Shadow-ray origin offset, relative to the magnitude of the coordinates.
#: float32 has a 2**-23 ~ 1.2e-7 relative ULP; Embree stores vertices and ray
#: origins in float32, so an offset must exceed a few ULPs of |p| to get the
#: origin off the receiver surface whatever its distance from the origin
#: (Waechter & Binder, Ray Tracing Gems ch. 6). 2**-17 ~ 7.6e-6 is 64 ULPs.
RAY_OFFSET_REL = 2.0**-17

#: Absolute floor of the shadow-ray offset, for points at the coordinate
#: origin where the relative term vanishes (in scene units).
RAY_OFFSET_ABS = 1e-6

#: Default tie tolerance of the depth composite: depths within this relative
#: difference (of the larger magnitude) count as equal (thesis section 3.3).
#: 1e-6 is ~8 float32 ULPs: values that only rounding separates are ties.
TIE_RTOL = 1e-6

#: Absolute part of the tie tolerance (scene units), for depths near zero.
TIE_ATOL = 1e-9

#: A triangle whose doubled area is below this fraction of the square of its
#: longest edge is degenerate (collinear vertices): its normal is undefined.
DEGENERATE_AREA_REL = 1e-12

#: Largest image (width * height) accepted from a file header unless the user
#: raises it: refuse before allocating (64 Mpixel = 8K x 8K).
MAX_PIXELS_DEFAULT = 8192 * 8192

#: Back-surface completion ('mirror') leaves a segment open when more than this
#: fraction of its boundary pixels lie on the image border: such a segment is
#: background seen through the frame (a ground plane that fills it), whose
#: silhouette is the frame, not an object outline. A compact object clipped by
#: the frame on one side keeps well under a third of its outline there.
MIRROR_BORDER_FRACTION = 0.3
