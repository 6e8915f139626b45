# A flexsense sweep as a Kubernetes Indexed Job: pod index I (JOB_COMPLETION_INDEX,
# 0..N-1) runs shard (I+1)/N through deploy/sweep/shard.sh and writes
# /out/sweep/shard_<I+1>_of_N.csv on a shared volume; a second Job merges them.
#
#   kubectl apply -f deploy/sweep/k8s-indexed-job.yaml -l step=shards
#   kubectl wait --for=condition=complete job/flexsense-sweep --timeout=2h
#   kubectl apply -f deploy/sweep/k8s-indexed-job.yaml -l step=merge
#   kubectl wait --for=condition=complete job/flexsense-sweep-merge --timeout=10m
#   kubectl logs job/flexsense-sweep-merge        # the sweep's summary
#
# (`-l` applies only the objects with that label: the merge Job must not start
# before every shard is written, else merge.sh fails naming the missing shards.)
#
# The image: flexsense on PATH and this repository's deploy/sweep/ and scenarios/
# under /opt/flexsense (e.g. `cargo build --release`, then copy target/release/flexsense
# to /usr/local/bin and the two directories to /opt/flexsense). Replace the image name.
#
# The shard count N appears three times and must agree: `completions`, SHARDS of
# the shard Job and SHARDS of the merge Job. Cores: a shard runs its runs in parallel
# with rayon, one thread per core it sees; RAYON_NUM_THREADS pins it to the pod's
# CPU limit (keep the two equal).
---
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: flexsense-sweep-out
  labels: {app: flexsense-sweep, step: shards}
spec:
  # Pods on different nodes write to it at once: a ReadWriteMany storage class
  # (NFS, CephFS, EFS, Filestore, ...). Set storageClassName to one of yours.
  accessModes: [ReadWriteMany]
  # storageClassName: nfs
  resources:
    requests:
      storage: 1Gi
---
apiVersion: batch/v1
kind: Job
metadata:
  name: flexsense-sweep
  labels: {app: flexsense-sweep, step: shards}
spec:
  completionMode: Indexed
  completions: 8          # N shards (= SHARDS below)
  parallelism: 4          # pods at a time
  backoffLimit: 8         # retries over all indices; a retried index rewrites its file
  template:
    metadata:
      labels: {app: flexsense-sweep, step: shards}
    spec:
      restartPolicy: Never
      containers:
        - name: shard
          image: registry.example.invalid/flexsense:latest
          workingDir: /opt/flexsense
          command: [/opt/flexsense/deploy/sweep/shard.sh]
          # SCENARIO then the sweep's arguments (the same for every index; shard.sh
          # adds --shard K/N and --out).
          args:
            - scenarios/paper_ivd_external_torque.toml
            - --vary
            - plant.chain.stiffness_nm_per_rad=-30%..+30%
            - --samples
            - "1000"
            - --seed
            - "1"
            - --seeds
            - "50"
          env:
            - {name: SHARDS, value: "8"}            # = completions
            - {name: OUT_DIR, value: /out/sweep}
            - {name: RAYON_NUM_THREADS, value: "4"} # = the CPU limit
          # JOB_COMPLETION_INDEX is set by Kubernetes in every pod of an Indexed Job.
          resources:
            requests: {cpu: "4", memory: 2Gi}
            limits: {cpu: "4", memory: 2Gi}
          volumeMounts:
            - {name: out, mountPath: /out}
      volumes:
        - name: out
          persistentVolumeClaim: {claimName: flexsense-sweep-out}
---
# The merge step: apply it once job/flexsense-sweep is complete (see the top).
apiVersion: batch/v1
kind: Job
metadata:
  name: flexsense-sweep-merge
  labels: {app: flexsense-sweep, step: merge}
spec:
  backoffLimit: 0
  template:
    metadata:
      labels: {app: flexsense-sweep, step: merge}
    spec:
      restartPolicy: Never
      containers:
        - name: merge
          image: registry.example.invalid/flexsense:latest
          workingDir: /opt/flexsense
          command: [/opt/flexsense/deploy/sweep/merge.sh]
          env:
            - {name: SHARDS, value: "8"}            # = completions of flexsense-sweep
            - {name: OUT_DIR, value: /out/sweep}
            - {name: MERGED, value: /out/sweep/merged.csv}
          resources:
            requests: {cpu: "1", memory: 1Gi}
            limits: {cpu: "1", memory: 1Gi}
          volumeMounts:
            - {name: out, mountPath: /out}
      volumes:
        - name: out
          persistentVolumeClaim: {claimName: flexsense-sweep-out}
