# A drivespace scan as a Kubernetes Indexed Job over a shared volume, then a merge Job.
#
#   kubectl apply -f deploy/k8s/scan-indexed-job.yaml -l 'app.kubernetes.io/component!=merge'
#   kubectl wait --for=condition=complete job/drivespace-scan --timeout=2h
#   kubectl apply -f deploy/k8s/scan-indexed-job.yaml -l app.kubernetes.io/component=merge
#
# (the volume and the scan Job first, the merge Job once the scan Job completes). Each pod evaluates the shard of its
# JOB_COMPLETION_INDEX out of DRIVESPACE_SHARDS (keep it equal to `completions`) and writes
# /out/mini-4d/parts/part-<i>-of-<n>.parquet; a retried pod keeps a part that is already there
# and verifies. The merge Job writes every output into /out/mini-4d: a folder inside the
# volume, since a scan replaces its output folder whole and a mount point cannot be replaced
# (drivespace refuses an --out that is one, before any work). The image must hold the drivespace
# binary and the scan files (e.g. a Debian image with `cargo install --path .` and scans/).
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: drivespace-out
spec:
  accessModes: ["ReadWriteMany"]   # every pod of the Job writes its part into it
  resources:
    requests:
      storage: 20Gi
---
apiVersion: batch/v1
kind: Job
metadata:
  name: drivespace-scan
  labels:
    app.kubernetes.io/name: drivespace
    app.kubernetes.io/component: scan
spec:
  completionMode: Indexed
  completions: 16
  parallelism: 16
  backoffLimitPerIndex: 3
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: scan
          image: registry.example.com/drivespace:latest
          command: ["drivespace", "scan", "scans/mini-cooper-se-4d.toml", "--out", "/out/mini-4d"]
          env:
            - name: DRIVESPACE_SHARDS   # = completions
              value: "16"
          resources:
            requests: { cpu: "2", memory: 4Gi }
            limits: { memory: 4Gi }
          volumeMounts:
            - { name: out, mountPath: /out }
      volumes:
        - name: out
          persistentVolumeClaim: { claimName: drivespace-out }
---
apiVersion: batch/v1
kind: Job
metadata:
  name: drivespace-merge
  labels:
    app.kubernetes.io/name: drivespace
    app.kubernetes.io/component: merge
spec:
  backoffLimit: 1
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: merge
          image: registry.example.com/drivespace:latest
          command: ["drivespace", "merge", "/out/mini-4d"]
          resources:
            requests: { cpu: "2", memory: 8Gi }
          volumeMounts:
            - { name: out, mountPath: /out }
      volumes:
        - name: out
          persistentVolumeClaim: { claimName: drivespace-out }
