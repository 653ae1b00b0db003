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

#: Alpha at or above which a layer counts as opaque in a pixel for the
#: depth composite's sub-pixel crossing estimate. A 16x16 supersampled pixel
#: that misses one sample has alpha 255/256 ~ 0.9961, below this; float16
#: stores 1.0 exactly and rounds values near 1 by 2**-11, above the margin.
OPAQUE_ALPHA = 1.0 - 2.0**-10

#: Offset, in pixels, from the centre of a pixel's footprint to the sub-sample
#: that holds its minimum depth on a plane, per axis (the contract stores the
#: minimum). An n x n stratified grid puts its outermost samples (n-1)/(2n)
#: from the centre (0.375 at n=4, 0.47 at n=16); 0.5 is the limit for fine or
#: jittered sampling, and errs by at most 1/8 pixel at n=4.
MIN_DEPTH_OFFSET = 0.5

#: Two one-sided depth differences whose ratio lies within [1/r, r] (same
#: sign) belong to one smooth surface, and their mean is the slope; otherwise
#: a crease or a depth edge lies between them and the gentler one is used.
SLOPE_AGREEMENT = 2.0

#: Back-surface completion ('mirror') leaves a segment open when more than this
#: fraction of its boundary pixels lie on the image border: such a segment is
#: background seen through the frame (a ground plane that fills it), whose
#: silhouette is the frame, not an object outline. A compact object clipped by
#: the frame on one side keeps well under a third of its outline there.
MIRROR_BORDER_FRACTION = 0.3

#: Stereo import: confidence (0..1) above which a matched depth is trusted
#: (alpha 1). The WLS confidence is nearly binary on real pairs: on the
#: Middlebury Motorcycle pair 80 % of the pixels score above 0.9 (1.4 % of
#: them off by more than 2 px) and 15 % score 0 (28 % off); the pixels in
#: between are depth edges. 0.5 splits the two groups.
STEREO_CONFIDENCE_THRESHOLD = 0.5

#: Stereo import: local standard deviation of the grey image (8-bit levels,
#: 7x7 window) below which a match has no evidence of its own. One level is
#: the quantization step: flatter windows match equally well at every
#: disparity, so their value comes from the smoothness term alone.
#: Confidence is scaled by ``min(1, std / this)``; on Motorcycle 0.15 % of
#: the pixels fall below half of it.
STEREO_TEXTURE_STD = 1.0

#: Widening of the boxes in the plan's shadow-volume test (reshadow.jobs.plan),
#: relative to the largest coordinate involved. It must cover the shadow-ray
#: origin offset (RAY_OFFSET_REL ~ 7.6e-6 of |p|, plus the normal's tilt),
#: float32 rounding of the BVH's vertices (~1.2e-7 relative) and the LP
#: solver's feasibility tolerance (1e-7); 1e-4 is ten times the sum and
#: costs nothing measurable in culling power (a box 10^4 times its margin).
CULL_MARGIN_REL = 1e-4

#: Back completion by facet slabs (reshadow.surface, back='slab'/'auto'):
#: normals within this angle belong to one planar facet. Grid normals of a
#: rendered plane agree to ~1e-6 rad; on noisy depth (stereo, 8-bit) they
#: scatter by degrees, and 5 degrees still separates a box's faces (90 apart)
#: while a sphere's visible cap spreads over ~90 degrees of normals.
FACET_ANGLE_DEG = 5.0

#: 'auto' completes a segment by facet slabs when its facets (clusters of at
#: least FACET_MIN_SHARE of its interior normals, at most FACET_MAX of them)
#: hold at least this share of its interior pixels; else it mirrors. A box
#: in the example scenes scores > 0.97, a sphere < 0.05 (5-degree caps of a
#: hemisphere of normals hold ~0.4 % each).
FACET_COVERAGE = 0.8

#: A flat facet given a thickness t (reshadow.surface, the contract's
#: ``reshadow:thickness``) reaches at most ``t / FLAT_FACET_COS`` deeper in
#: planar depth than its deepest point: the depth bound of its back for
#: shadow-volume culling (reshadow.jobs.plan), exact for facets within 45 degrees
#: of face-on and a cap on more oblique ones.
FLAT_FACET_COS = 0.7071

#: A facet must gather this share of a segment's interior normals: fewer are
#: edge pixels or curvature, not a face.
FACET_MIN_SHARE = 0.02

#: Most facets sought per segment (a box shows at most 3 faces; a faceted
#: object seldom shows more than 8 that each hold 2 % of its pixels).
FACET_MAX = 8

#: A back-completion vertex that moves less than this times its coordinate
#: magnitude stays where it is (reshadow.surface): the silhouette plane of a
#: flat object is fitted in float64 to ~1e-15 relative, and a move at that
#: scale would only add reversed copies of the front faces. 1e-9 is far
#: below any thickness a depth image can resolve (float32: ~1e-7).
BACK_MOVE_REL = 1e-9

#: A light whose direction makes a cosine below this with the receiver's
#: normal lies in the receiver's plane as far as the ray offset can tell
#: (reshadow.shadows.caster): the origin is then pushed to the normal's side (the
#: side the camera sees) instead of by the sign of rounding noise. Grid
#: normals from float32 depth wobble by ~1e-5 rad; 1e-4 (0.006 degrees) is
#: ten times that, and a light that close to the plane lights it by a
#: Lambert factor under 1e-4 either way.
GRAZING_SIDE_COS = 1e-4

#: Sideways move of a ray cast a second time because Embree let it through a
#: shared vertex (reshadow.shadows.ray), as a fraction of the shadow-ray origin
#: offset (RAY_OFFSET_REL * |o| + RAY_OFFSET_ABS) at the ray's origin. An
#: eighth keeps a ray that left a surface off it whichever way it moves, and
#: is still 8 float32 ULPs of |o|, past the rounding that opens the gap (a
#: 1080p flat fan: none of 2 M rays aimed at its vertices gets through).
WATERTIGHT_SHIFT_FRACTION = 0.125

#: Receivers shaded at every n-th pixel (reshadow.shadows.backends.raycast,
#: ``receiver_density``): a pixel takes the mix of the samples around it
#: only where each lies on its surface, its depth within this fraction of
#: the pixel's own per pixel of separation. A ground plane seen at 10
#: degrees changes depth by ~0.5 % a pixel at 1080p and 55 degrees of view;
#: separate objects differ by far more than 2 %.
RECEIVER_DEPTH_REL = 0.02

#: ... and only where the samples' blocked fractions differ by at most this
#: for every light: a hard shadow's edge (0 next to 1) is always cast
#: exactly. Where an area light is sampled with several rays, one sample's
#: share of it is the most instead (reshadow.shadows.backends.raycast): a
#: wide penumbra is interpolated, a shadow a few pixels wide is cast.
RECEIVER_SPREAD = 0.25

#: Share of the machine's physical memory that one run may plan to use
#: (``--maxmemory``'s default, reshadow._budget): half leaves room for the
#: operating system, the interpreter and the libraries' own buffers, so that
#: a request the budget lets through does not push the machine into swap.
MAX_MEMORY_FRACTION = 0.5

#: The memory budget in bytes where the physical memory cannot be read
#: (not POSIX, or a sandbox that hides it): 8 GB.
MAX_MEMORY_FALLBACK = 8 * 10**9

#: A pair's two receivers are shaded side by side where the budget holds
#: this many times one pass's estimate (ShadowSettings.check_memory). A
#: whole command, both passes one after the other, peaks at two to three
#: times the estimate (the 1080p yard's plain command at 2.9 times, the 8K
#: ball's final at 2.0); side by side the yard's peaks 10 % higher, the
#: ball's final 30 %: within four estimates.
SIDE_BY_SIDE_ESTIMATES = 4.0

#: Most frames one range may hold (``--frames``, a job's ``frames``): a
#: million frames is 11.5 hours at 24 frames a second, far beyond any shot
#: or sequence, and checking that many outputs already takes seconds.
MAX_FRAMES = 10**6

#: Screen-space margin (pixels) of the heightfield ray backend
#: (reshadow.shadows.ray._heightfield): each triangle is binned in the cells
#: its projected box (less ``HEIGHTFIELD_SLACK_PX``) covers, and a ray's part
#: inside a grid cell is taken over the cell widened by this, so that the
#: slack and the float64 rounding of the projections (~1e-16 relative,
#: ~1e-12 px at 8K) never drop a triangle a ray meets from the cells it
#: visits. 2e-2 px is the slack plus a margin far above that rounding, and
#: far below a cell (2 px): about 1 % more of a ray's path per cell.
HEIGHTFIELD_PAD_PX = 2e-2

#: Slack of the heightfield's binning: a triangle is listed in the cells its
#: projected box shrunk by this covers, so that one whose vertices land a
#: hair past a cell side (a reconstruction's corner vertices, next to the
#: pixel corners the cells' sides run through) is listed in one cell, not
#: two; what it leaves out lies within the pad (twice this: the other half
#: covers rounding, far above it). Nearly every such hair is under 1e-3 px.
HEIGHTFIELD_SLACK_PX = 1e-2

#: Relative margin of the heightfield backend's depth ranges and mesh box,
#: times the largest coordinate (or depth) magnitude, for the same reason:
#: float64 rounding of the depth along a ray is ~1e-16 relative; 1e-9 is
#: millions of times that and still far below the float32 resolution
#: (~1e-7) of the vertices themselves.
HEIGHTFIELD_PAD_REL = 1e-9

#: Screen margin (pixels) and relative depth and box margin of the proxy
#: that tells which rays may meet a caster before its mesh is built
#: (reshadow.shadows.ray._proxy). The proxy is computed from the float64
#: points; the mesh it stands for is rounded to float32 (~6e-8 relative)
#: when built. 1e-5 relative and 0.05 px are far above that rounding and
#: still tight: a ray they let through that misses costs one more query.
PROXY_PAD_PX = 0.05
PROXY_PAD_REL = 1e-5

#: A caster whose points all lie within this fraction of the largest
#: coordinate magnitude of its local frame (its box's half extent) of one
#: plane is that plane (reshadow.shadows.ray._plane): a float32 depth puts
#: a plane's points ~6e-8 of their distance off it (a renderer's, a few
#: times that); a ray the plane and its mesh answer differently passes
#: within that much of the surface (a tie), or starts on it (a receiver on
#: the plane: the plane scene's band).
PLANE_TOL_REL = 1e-6

#: Casters with fewer depth pixels than this are reconstructed at once
#: rather than deferred behind a proxy (reshadow.shadows.geometry): their
#: surface costs about what the proxy's own pass does (256 x 256 pixels:
#: tens of milliseconds), and an empty surface is then known up front.
DEFER_MIN_PIXELS = 1 << 16
