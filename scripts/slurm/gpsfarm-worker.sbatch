#!/bin/bash
# gpsfarm workers as a Slurm job array: each array task runs one `gpsfarm worker` with one job slot
# per CPU of the task, pulling jobs from the coordinator until the sweep is done or the task is
# stopped (docs/farm-guide.md, "Under Slurm"). `gpsfarm run --launcher slurm` submits this very file
# (compiled into the binary); by hand:
#
#   GPSFARM_COORDINATOR=tcp://login1:5555 sbatch --array=1-10 gpsfarm-worker.sbatch
#
# Settings, from the environment of sbatch (which passes it to the job):
#   GPSFARM_COORDINATOR   the coordinator's endpoint, reachable from the compute nodes (required)
#   GPSFARM               the gpsfarm binary, at the same path on every node (default: on PATH)
#   GPSFARM_CURVE_SECRET  the workers' CURVE secret key file (0600), with
#   GPSFARM_SERVER_KEY    the coordinator's public key file: for a coordinator that is not on
#                         loopback (docs/farm-guide.md, "Security model")
#
# Signals: Slurm stops a task with SIGTERM (scancel, preemption, requeue, the time limit) and
# SIGKILL KillWait seconds later; the worker hands its running jobs back at once on SIGTERM, so the
# coordinator requeues them without waiting for a lease (they restart from their first iteration).
# To have workers finish their jobs instead near the time limit, add `--signal=B:USR1@SECONDS`
# with about the length of one job: SIGUSR1 makes a worker drain (no new jobs; it exits when its
# running ones are done). Options given to sbatch override the ones below.
#SBATCH --job-name=gpsfarm-worker
#SBATCH --cpus-per-task=1
#SBATCH --time=04:00:00
#SBATCH --output=gpsfarm-worker-%A_%a.log

if [ -z "${GPSFARM_COORDINATOR:-}" ]; then
  echo "gpsfarm-worker.sbatch: set GPSFARM_COORDINATOR=tcp://HOST:PORT (the coordinator)" >&2
  exit 2
fi
args=(worker --connect "$GPSFARM_COORDINATOR" --slots "${SLURM_CPUS_PER_TASK:-1}")
# The name says where each attempt ran (the store's attempts, the coordinator's log): array job and
# task as Slurm writes them, and which run of a requeued task.
name="slurm-${SLURM_ARRAY_JOB_ID:-$SLURM_JOB_ID}_${SLURM_ARRAY_TASK_ID:-0}"
if [ "${SLURM_RESTART_COUNT:-0}" != 0 ]; then name="$name-r$SLURM_RESTART_COUNT"; fi
args+=(--name "$name")
if [ -n "${GPSFARM_CURVE_SECRET:-}" ]; then
  args+=(--curve-secret "$GPSFARM_CURVE_SECRET" --server-key "${GPSFARM_SERVER_KEY:?set GPSFARM_SERVER_KEY too}")
fi
# exec: the worker is the batch step's process, so Slurm's signals reach it directly.
exec "${GPSFARM:-gpsfarm}" "${args[@]}"
