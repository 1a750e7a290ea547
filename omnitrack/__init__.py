"""omnitrack: people detection and tracking in omnidirectional (catadioptric / overhead fisheye) video.

Importing the package is cheap: it must not import numba or cv2 (``omnitrack --help`` stays under a second).
"""

__version__ = "0.1.0"
