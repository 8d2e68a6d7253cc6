# A bundlebake bake split into shards as a Kubernetes Indexed Job: one pod per shard, the
# shard index from JOB_COMPLETION_INDEX (set by Kubernetes for completionMode: Indexed).
# Every pod writes its shard folder on a shared volume; merge.yaml then adds them up.
#
# Assumes: an image with bundlebake on its PATH and a Vulkan driver (the project's
# scripts/setup-debian.sh on Debian 12 installs everything; a GPU node needs its vendor's
# Vulkan ICD and device plugin), and a ReadWriteMany volume claim "bundlebake-work" that holds
# the scene under /work/scene and receives /work/shards/<i>.
#
#   kubectl apply -f deploy/kubernetes/bake-shards.yaml
#   kubectl wait --for=condition=complete --timeout=24h job/bundlebake-shards
#   kubectl apply -f deploy/kubernetes/merge.yaml
#
# SHARDS must equal completions (and the merge's list of shard folders). A pod that fails is
# retried (backoffLimitPerIndex); a retried shard rewrites its folder all or nothing.
apiVersion: batch/v1
kind: Job
metadata:
  name: bundlebake-shards
spec:
  completionMode: Indexed
  completions: 4
  parallelism: 4
  backoffLimitPerIndex: 2
  maxFailedIndexes: 0
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: bake
          image: bundlebake:latest
          env:
            - name: SHARDS
              value: "4"
          command: ["/bin/sh", "-c"]
          args:
            - >-
              bundlebake bake /work/scene/scene.gltf
              -o /work/shards/$JOB_COMPLETION_INDEX
              --directions 4096
              --shard $JOB_COMPLETION_INDEX/$SHARDS
          volumeMounts:
            - name: work
              mountPath: /work
      volumes:
        - name: work
          persistentVolumeClaim:
            claimName: bundlebake-work
