"""dmp_recognition: online action recognition through an action generation mechanism.

Core library (this package and its subpackages ``dmp``, ``recognition``, ``datasets``, ``evaluation``)
imports only numpy, scipy and torch. The adapters live in ``mocap`` (VZ4000 driver, LCM), ``ros``
(rospy nodes), ``robot`` (iCub backends) and ``console`` (operator UI); none of them is imported here.
"""

from pkgutil import extend_path

# The generated ROS messages (dmp_recognition.msg / .srv) live in the catkin devel or install space, the code
# here. Whichever copy of this package Python finds first, its path also covers every other one on sys.path
# (catkin's shim of dmp_recognition_lcm puts the source folder first on sys.path when imported before us).
__path__ = extend_path(__path__, __name__)

__version__ = "0.1.0"
