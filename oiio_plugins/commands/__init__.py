"""Commands of the ``reshadow`` command line, one decorated function each.

Every module of this package is imported by
:func:`oiio_plugins._registry.load_commands`: a new module here is picked up
without being listed. Modules must not import heavy packages (OpenImageIO,
numpy, trimesh, cv2, pyvista) at import time; import them inside commands.
"""
