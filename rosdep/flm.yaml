# rosdep keys flm needs that rosdep's base lists may lack (installed with pip).
python3-rosbags-pip:
  ubuntu:
    pip:
      packages: [rosbags]
  debian:
    pip:
      packages: [rosbags]
