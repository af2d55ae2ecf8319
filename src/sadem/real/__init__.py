"""The real robot and its simulated twin (paper Sec. V-C): calibrated depth cameras
(:mod:`~sadem.real.cameras`: the Azure Kinect DK rig and a MuJoCo-rendered one with the
sensor's noise), fusion, segmentation and ICP tracking on Open3D
(:mod:`~sadem.real.perception`), a global start for ICP and pose comparisons up to an
object's symmetries (:mod:`~sadem.real.localization`), a point-cloud source for the envs
(:mod:`~sadem.real.source`), the arm (:mod:`~sadem.real.robot`, :mod:`~sadem.real.ur5e`),
the pipeline over all of them (:mod:`~sadem.real.run`), and a low-level policy that
searches a simulated twin staged from the observation (:mod:`~sadem.real.twin_policy`).

Needs the ``twin`` extra (``pip install sadem[twin]``: Open3D, mink); the real cameras
also need ``pyk4a``, the real arm ``ur-rtde``. Only the CLI imports it, when a command
asks for it.
"""
