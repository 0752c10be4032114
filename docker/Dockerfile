# The stack in a container: the same ./mde setup that the tests use, on Debian 12 + Python 3.11.
FROM python:3.11-slim-bookworm

RUN apt-get update \
 && apt-get install -y --no-install-recommends cmake g++ make git \
      libegl1 libegl-mesa0 libgl1-mesa-dri libgbm1 \
 && rm -rf /var/lib/apt/lists/*

WORKDIR /mde
# Dependencies first, so a code change does not reinstall them.
COPY requirements.lock requirements.in ./
COPY mde ./mde
COPY mdecli ./mdecli
COPY ros_ws/src ./ros_ws/src
COPY src ./src
COPY config ./config
COPY docker/stacks ./docker/stacks
RUN ./mde setup

ENV MUJOCO_GL=egl \
    PYOPENGL_PLATFORM=egl \
    ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET
# One node per container: compose passes the stack file and the node to run.
ENTRYPOINT ["./mde"]
CMD ["up", "--config", "config/stack/emulated.yaml"]
