# clutch_rig on the official ROS 2 Kilted image. Untested here (no Docker engine on the dev
# machines); linted with hadolint by scripts/test.
FROM ros:kilted-ros-base

SHELL ["/bin/bash", "-o", "pipefail", "-c"]

# Physics core and analysis dependencies from Debian; the MCAP libraries from PyPI.
# hadolint ignore=DL3008
RUN apt-get update \
    && apt-get install -y --no-install-recommends \
       python3-numpy python3-scipy python3-matplotlib python3-yaml python3-tqdm python3-pip \
    && rm -rf /var/lib/apt/lists/*
RUN pip3 install --no-cache-dir --break-system-packages mcap==1.6.0 mcap-ros2-support==0.6.0

WORKDIR /ws
COPY ros2_ws/src ./src
RUN source /opt/ros/kilted/setup.bash \
    && colcon build --event-handlers console_direct- \
    && rm -rf build log

COPY docker/entrypoint.sh /entrypoint.sh
ENTRYPOINT ["/entrypoint.sh"]
CMD ["ros2", "launch", "clutch_rig", "rig.launch.py"]
