# The stack in a container: the same ./mde setup that the tests use, on Debian 12 + Python 3.11.
FROM python:3.11-slim-bookworm

# Where torch comes from: the PyTorch project's CPU wheel index by default (the lock's torch pin,
# as its "+cpu" build, some hundred MB). For the CUDA build pass another of PyTorch's indexes,
# e.g. --build-arg TORCH_INDEX=https://download.pytorch.org/whl/cu128, or an empty value for
# whatever PyPI resolves the pin to (the CUDA build on Linux x86-64).
ARG TORCH_INDEX=https://download.pytorch.org/whl/cpu

RUN apt-get update \
 && apt-get install -y --no-install-recommends cmake g++ make git \
      libegl1 libegl-mesa0 libgl1-mesa-dri libgbm1 \
 && rm -rf /var/lib/apt/lists/*

WORKDIR /mde
# Dependencies first, in a layer of their own: only the lock and the set-up code are copied
# before it, so a change to the code does not reinstall the packages.
COPY requirements.lock requirements.in ./
COPY mde ./mde
COPY mdecli/__init__.py mdecli/__main__.py mdecli/setup_env.py ./mdecli/
RUN MDE_TORCH_INDEX="${TORCH_INDEX}" ./mde setup --deps-only

# Then the code, and the workspace build on top of the installed packages.
COPY mdecli ./mdecli
COPY ros_ws/src ./ros_ws/src
COPY src ./src
COPY config ./config
RUN MDE_TORCH_INDEX="${TORCH_INDEX}" ./mde setup

ENV MUJOCO_GL=egl \
    PYOPENGL_PLATFORM=egl \
    ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET
# One node per container: compose passes the node to run (`up --only <node>`).
ENTRYPOINT ["./mde"]
CMD ["up", "--config", "config/stack/emulated.yaml"]
