# Multi-node recipe: an MLflow tracking server and a KubeRay RayJob that runs a gcrsl sweep
# on a Ray cluster of the gcrsl image (docker/Dockerfile). Needs the KubeRay operator
# (https://docs.ray.io/en/latest/cluster/kubernetes/) and a shared store for Tune's results
# (an S3 bucket here; any pyarrow.fs URI works). Before applying:
#   1. build the image and make it visible to the cluster under the tag used below:
#        docker build -f docker/Dockerfile -t gcrsl:0.1.0 .
#        kind load docker-image gcrsl:0.1.0     # or push it to your registry and rename it
#      (imagePullPolicy IfNotPresent: a local image is used as it is, never pulled);
#   2. fill the Secret gcrsl-s3 below (or replace it with your cluster's credentials) and
#      replace YOUR-BUCKET;
#   3. create the cluster's Ray token (token auth: every node, the job's driver and its
#      submitter must present it; nothing else can submit jobs or reach the dashboard):
#        kubectl create secret generic gcrsl-ray-token --from-literal=auth_token="$(openssl rand -hex 32)"
#      (with KubeRay >= 1.5.1, `authOptions: {mode: token}` in rayClusterSpec makes one for you);
#   4. kubectl apply -f docker/kuberay-sweep.yaml
# Follow the job with `kubectl logs -f job/gcrsl-m-ablation`; the MLflow UI is
# `kubectl port-forward svc/mlflow 5000` then http://localhost:5000.
---
apiVersion: v1
kind: Secret
metadata:
  name: gcrsl-s3
type: Opaque
stringData:  # read by pyarrow's S3 filesystem on the head (driver) and the workers (trials)
  AWS_ACCESS_KEY_ID: "REPLACE-ME"
  AWS_SECRET_ACCESS_KEY: "REPLACE-ME"
  AWS_DEFAULT_REGION: "us-east-1"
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
# The driver's own state that must outlive the head pod: the Optuna study of
# sweeps/optuna_search.py (--optuna-storage sqlite:////var/lib/gcrsl/state/optuna.db).
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: gcrsl-head-state
spec:
  accessModes: ["ReadWriteOnce"]
  resources:
    requests:
      storage: 1Gi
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
          image: gcrsl:0.1.0
          imagePullPolicy: IfNotPresent
          # MLflow >= 3.5 refuses Host headers it does not know (DNS-rebinding guard): the
          # service names the driver and a port-forward use must be listed
          command: ["mlflow", "server", "--host", "0.0.0.0", "--port", "5000",
                    "--backend-store-uri", "sqlite:////mlflow/mlflow.db",
                    "--artifacts-destination", "/mlflow/artifacts", "--serve-artifacts",
                    "--allowed-hosts",
                    "mlflow,mlflow:5000,mlflow.default.svc.cluster.local,mlflow.default.svc.cluster.local:5000,localhost,localhost:5000,127.0.0.1:5000"]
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
      RAY_AUTH_MODE: token  # the driver's token comes from the head container's env
      RAY_JOB_STOP_WAIT_TIME_S: "60"
  # the pod that runs `ray job submit` against the head must present the token too
  submitterPodTemplate:
    spec:
      restartPolicy: Never
      containers:
        - name: ray-job-submitter
          image: gcrsl:0.1.0
          imagePullPolicy: IfNotPresent
          env:
            - {name: RAY_AUTH_MODE, value: token}
            - name: RAY_AUTH_TOKEN
              valueFrom: {secretKeyRef: {name: gcrsl-ray-token, key: auth_token}}
  rayClusterSpec:
    rayVersion: "2.61.0"  # = ray in constraints.txt, the image's lock
    headGroupSpec:
      rayStartParams:
        dashboard-host: "0.0.0.0"
        num-cpus: "0"  # the head only runs the driver; trials go to the workers
      template:
        spec:
          securityContext:
            fsGroup: 1000
          containers:
            - name: ray-head
              image: gcrsl:0.1.0
              imagePullPolicy: IfNotPresent
              env:
                # `ray start` reads them too, not only the job: every node must agree
                - {name: RAY_AUTH_MODE, value: token}
                - name: RAY_AUTH_TOKEN
                  valueFrom: {secretKeyRef: {name: gcrsl-ray-token, key: auth_token}}
              envFrom:
                - secretRef: {name: gcrsl-s3}
              resources:
                requests: {cpu: "2", memory: 8Gi}
                limits: {cpu: "2", memory: 8Gi}
              ports:
                - {containerPort: 6379, name: gcs}
                - {containerPort: 8265, name: dashboard}
              volumeMounts:
                - {name: head-state, mountPath: /var/lib/gcrsl/state}
          volumes:
            - name: head-state
              persistentVolumeClaim: {claimName: gcrsl-head-state}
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
                image: gcrsl:0.1.0
                imagePullPolicy: IfNotPresent
                env:
                  - {name: RAY_AUTH_MODE, value: token}
                  - name: RAY_AUTH_TOKEN
                    valueFrom: {secretKeyRef: {name: gcrsl-ray-token, key: auth_token}}
                envFrom:
                  - secretRef: {name: gcrsl-s3}
                resources:
                  requests: {cpu: "8", memory: 16Gi}
                  limits: {cpu: "8", memory: 16Gi}
