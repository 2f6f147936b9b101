# The sweep of spec.toml as a Kubernetes Indexed Job: one shard per completion index, into a
# shared volume; then merge the shards' folders (kubectl exec into a pod on the volume, or a
# second Job):  hil-sim sweep merge /data/sweep/shard-* --out /data/sweep/all
# Untested against a live cluster (tests/sweep-check.sh checks its structure and that its
# command is the Slurm script's). The image is the one examples/sweep/Containerfile builds
# (hil-sim on PATH, this repository at /work): podman build -t ssmr-hil-sim:latest -f examples/sweep/Containerfile .
apiVersion: batch/v1
kind: Job
metadata:
  name: ssmr-sweep
spec:
  completionMode: Indexed
  completions: 4
  parallelism: 4
  backoffLimit: 0
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: sweep
          image: ssmr-hil-sim:latest
          workingDir: /work
          command: ["/bin/sh", "-c"]
          args:
            - hil-sim sweep --spec examples/sweep/spec.toml --out "/data/sweep/shard-$JOB_COMPLETION_INDEX" --shard "$JOB_COMPLETION_INDEX/4" --jobs 2 --no-plots
          resources:
            requests:
              cpu: "2"
              memory: 512Mi
          volumeMounts:
            - name: data
              mountPath: /data
      volumes:
        - name: data
          persistentVolumeClaim:
            claimName: ssmr-sweep-data
