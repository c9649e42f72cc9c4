<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ctr_core</name>
  <version>0.1.0</version>
  <description>Kinematics of concentric tube robots: robot descriptions and a fast
    forward-kinematics solver. Plain Python, no ROS dependency at run time.</description>
  <maintainer email="ctr@example.com">CTR project</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <!-- numba compiles the np.linalg calls of _solver.py against SciPy's LAPACK; reference.py
       (the independent reference solver) integrates and solves with SciPy -->
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- the plots of demo.py -->
  <exec_depend>python3-matplotlib</exec_depend>
  <!-- pip: safetensors (no rosdep key; requirements.txt at the repository root pins them) -->
  <!-- Training-only extras, not needed at run time (see TRAINING_ONLY_CTR_CORE_MODULES in
       tests/test_manifests.py): torch stable-baselines3 gymnasium tensorboard; install them
       from requirements.txt. -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
