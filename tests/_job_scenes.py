"""The small moving-ball scene the job tests render (library and CLI alike)."""


def moving_ball(width: int, height: int, frames: int | None = None) -> dict:
    """A ball that moves 5 units per frame over a 5x5 floor, one point light."""
    scene = {
        "ambient": 0.2,
        "camera": {"eye": [2.5, 5, 11], "target": [2.5, 0.5, 0], "fov": 55,
                   "width": width, "height": height},
        "lights": [{"type": "point", "position": [-4, 6, 1], "intensity": 0.8}],
        "objects": [
            {"name": "ball", "type": "sphere", "center": [-0.8, 1, 0],
             "radius": 0.7, "move_per_frame": [5.0, 0, 0]},
            {"name": "floor", "type": "plane", "point": [0, 0, 0],
             "normal": [0, 1, 0], "size": [5, 5]},
        ],
    }  # fmt: skip
    if frames is not None:
        scene["animation"] = {"frames": frames}
    return scene
