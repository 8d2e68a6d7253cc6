# The merge of bake-shards.yaml's shards into the light maps, previews, manifest and baked
# glTF one bake of all the directions writes (/work/out). Run it once that Job is complete:
#
#   kubectl wait --for=condition=complete --timeout=24h job/bundlebake-shards
#   kubectl apply -f deploy/kubernetes/merge.yaml
#
# The merge reads the scene from the path the shards' command line gave (/work/scene/...,
# the same volume), checks that the shards belong to one bake and that none is missing, and
# needs no GPU.
apiVersion: batch/v1
kind: Job
metadata:
  name: bundlebake-merge
spec:
  backoffLimit: 1
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: merge
          image: bundlebake:latest
          command: ["/bin/sh", "-c"]
          args:
            - >-
              bundlebake merge /work/shards/0 /work/shards/1 /work/shards/2 /work/shards/3
              -o /work/out
          volumeMounts:
            - name: work
              mountPath: /work
      volumes:
        - name: work
          persistentVolumeClaim:
            claimName: bundlebake-work
