"""climbopt-displaced-joints: an example third-party climbopt plugin package.

- morphology ``displaced-joints``: the tail morphology with the hip A and the tail joint C
  displaced within the body (parameters ``hip_x``, ``hip_y``, ``tail_joint_x``,
  ``tail_joint_y``, m, body frame; all 0 is the ``tail`` morphology);
- phase sequence ``stance-tailoff-flight-stance``: push (all contacts), tailoff (foot only),
  flight (none), landing (all).
"""

__version__ = "0.1.0"
