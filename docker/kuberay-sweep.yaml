# Multi-node recipe: an MLflow tracking server and a KubeRay RayJob that runs a gcrsl sweep
# on a Ray cluster of the gcrsl image (docker/Dockerfile). Needs the KubeRay operator
# (https://docs.ray.io/en/latest/cluster/kubernetes/) and a shared store for Tune's results
# (an S3 bucket here; any pyarrow.fs URI works). Apply with
#   kubectl apply -f docker/kuberay-sweep.yaml
# and follow the job with `kubectl logs -f job/gcrsl-m-ablation`.
---
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: mlflow-store
spec:
  accessModes: ["ReadWriteOnce"]
  resources:
    requests:
      storage: 10Gi
---
# One server process owns the SQLite file, so concurrent writers never meet on it;
# use a PostgreSQL backend URI instead for a busy team.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: mlflow
spec:
  replicas: 1
  selector:
    matchLabels: {app: mlflow}
  template:
    metadata:
      labels: {app: mlflow}
    spec:
      containers:
        - name: mlflow
          image: gcrsl:latest
          command: ["mlflow", "server", "--host", "0.0.0.0", "--port", "5000",
                    "--backend-store-uri", "sqlite:////mlflow/mlflow.db",
                    "--artifacts-destination", "/mlflow/artifacts", "--serve-artifacts"]
          ports:
            - containerPort: 5000
          volumeMounts:
            - {name: store, mountPath: /mlflow}
      securityContext:
        fsGroup: 1000
      volumes:
        - name: store
          persistentVolumeClaim: {claimName: mlflow-store}
---
apiVersion: v1
kind: Service
metadata:
  name: mlflow
spec:
  selector: {app: mlflow}
  ports:
    - port: 5000
      targetPort: 5000
---
apiVersion: ray.io/v1
kind: RayJob
metadata:
  name: gcrsl-m-ablation
spec:
  # The image holds the project; the driver runs in /opt/gcrsl, so paths are absolute.
  entrypoint: >-
    python /opt/gcrsl/sweeps/m_ablation.py --preset paper
    --storage s3://YOUR-BUCKET/gcrsl/ray_results
    --tracking-uri http://mlflow.default.svc.cluster.local:5000
  shutdownAfterJobFinishes: true
  ttlSecondsAfterFinished: 600
  runtimeEnvYAML: |
    env_vars:
      RAY_AUTH_MODE: disabled
  rayClusterSpec:
    rayVersion: "2.60.0"
    headGroupSpec:
      rayStartParams:
        dashboard-host: "0.0.0.0"
        num-cpus: "0"  # the head only runs the driver; trials go to the workers
      template:
        spec:
          containers:
            - name: ray-head
              image: gcrsl:latest
              resources:
                requests: {cpu: "2", memory: 8Gi}
                limits: {cpu: "2", memory: 8Gi}
              ports:
                - {containerPort: 6379, name: gcs}
                - {containerPort: 8265, name: dashboard}
    workerGroupSpecs:
      - groupName: cpu
        replicas: 4
        minReplicas: 1
        maxReplicas: 8
        rayStartParams: {}
        template:
          spec:
            containers:
              - name: ray-worker
                image: gcrsl:latest
                resources:
                  requests: {cpu: "8", memory: 16Gi}
                  limits: {cpu: "8", memory: 16Gi}
