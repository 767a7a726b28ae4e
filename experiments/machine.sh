#!/usr/bin/env bash
# What a GPU call's figures ran on, for the file beside them: the commit, the card (name,
# memory, driver), Python and the jax / mujoco versions.   experiments/machine.sh > OUT/machine.txt
py=${PYTHON:-python3}
git rev-parse HEAD 2>/dev/null
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader
"$py" --version
"$py" -c "import jax, mujoco; print('jax', jax.__version__, 'mujoco', mujoco.__version__)"
