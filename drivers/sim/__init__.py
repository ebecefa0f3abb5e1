"""MuJoCo simulator: world generation (:mod:`.world`), the simulator core (:mod:`.core`), sensor and
drive models (:mod:`.sonar`, :mod:`.odometry`), the ``sim.mujoco`` plugin (:mod:`.plugin`) and run
reports (:mod:`.report`). Heavy imports (mujoco, cv2) happen in the submodules."""
