"""dmp_recognition: online action recognition through an action generation mechanism.

Core library (this package and its subpackages ``dmp``, ``recognition``, ``datasets``, ``evaluation``)
imports only numpy, scipy and torch. The adapters live in ``mocap`` (VZ4000 driver, LCM), ``ros``
(rospy nodes), ``robot`` (iCub backends) and ``console`` (operator UI); none of them is imported here.
"""

__version__ = "0.1.0"
