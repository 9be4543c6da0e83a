# hns: the inverse-dynamics API. Image: hns:<version>, built from the repository's Dockerfile
# (`docker build -t hns:0.1.0 .`); to pull it from a registry, name it in an overlay's
# `images:` (docs/deploy.md, "Deploying on Kubernetes").
#
# Sizing (docs/deploy.md, measured with bench/bench_memory.py): 2 workers per pod, one CPU
# each; a worker needs ~0.25 GiB idle plus ~1.8 kB per frame in flight. The admission budget
# HNS_MAX_FRAMES_IN_FLIGHT (default 4,000,000 frames per worker) then bounds a worker at
# 0.25 GiB + 4e6 x 1.8 kB = 6.95 GiB, so 2 workers: 14 GiB. Lower the budget to shrink the pod.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: hns
  labels:
    app.kubernetes.io/name: hns
    app.kubernetes.io/component: api
spec:
  # No `replicas`: the HorizontalPodAutoscaler (hpa.yaml) owns the count; a fixed value here
  # would reset it on every apply.
  revisionHistoryLimit: 5
  strategy:
    type: RollingUpdate
    rollingUpdate:
      maxSurge: 1
      maxUnavailable: 0
  selector:
    matchLabels:
      app.kubernetes.io/name: hns
      app.kubernetes.io/component: api
  template:
    metadata:
      labels:
        app.kubernetes.io/name: hns
        app.kubernetes.io/component: api
      annotations:
        # For Prometheus set-ups that discover pods by annotation; every worker is counted
        # whichever answers the scrape (multiprocess mode).
        prometheus.io/scrape: "true"
        prometheus.io/port: "8000"
        prometheus.io/path: /metrics
    spec:
      automountServiceAccountToken: false  # the service never talks to the API server
      # Without this, a Service named hns in the namespace injects HNS_PORT=tcp://10.x.y.z:80
      # (and HNS_SERVICE_HOST, ...) into the container: HNS_* is the service's settings prefix.
      enableServiceLinks: false
      # preStop (10 s) + HNS_GRACEFUL_SHUTDOWN_SECONDS (60 s: a 1M-frame request takes 9-19 s
      # here) + 5 s for the lifespan shutdown and the processes' exit.
      terminationGracePeriodSeconds: 75
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001   # the Dockerfile's hns user
        runAsGroup: 10001
        fsGroup: 10001
        seccompProfile:
          type: RuntimeDefault
      containers:
        - name: hns
          image: hns:0.1.0
          imagePullPolicy: IfNotPresent
          ports:
            - name: http
              containerPort: 8000
              protocol: TCP
          env:
            - {name: HNS_HOST, value: "0.0.0.0"}
            - {name: HNS_PORT, value: "8000"}
            - {name: HNS_WORKERS, value: "2"}
            - {name: HNS_LOG_LEVEL, value: info}
            - {name: HNS_METRICS_DIR, value: /run/hns/metrics}
            # The Host names answered (DNS-rebinding defence, docs/security.md): the Service's names in
            # this namespace; the pod's own IP (the probes' Host) is always answered. Add an ingress's
            # host in an overlay.
            - name: POD_NAMESPACE
              valueFrom: {fieldRef: {fieldPath: metadata.namespace}}
            - name: HNS_ALLOWED_HOSTS
              value: "hns,hns.$(POD_NAMESPACE),hns.$(POD_NAMESPACE).svc,hns.$(POD_NAMESPACE).svc.cluster.local"
            - {name: HNS_GRACEFUL_SHUTDOWN_SECONDS, value: "60"}
            # Admission control (frames in flight per worker): the memory limit below is sized
            # for this value; change both together.
            - {name: HNS_MAX_FRAMES_IN_FLIGHT, value: "4000000"}
            # One thread per worker for BLAS and OpenMP: they would otherwise start one per core
            # of the node, not of the pod's CPU limit, and be throttled.
            - {name: OMP_NUM_THREADS, value: "1"}
            - {name: OPENBLAS_NUM_THREADS, value: "1"}
            - {name: MKL_NUM_THREADS, value: "1"}
          resources:
            requests:
              cpu: "2"
              memory: 14Gi
            limits:
              cpu: "2"
              memory: 14Gi
          # A worker listens only once its warm-up is done (uvicorn serves after the lifespan
          # startup): until the first is warm, probes are refused. The image's prebuilt kernel cache
          # is copied into the /tmp emptyDir at start (HNS_NUMBA_CACHE_SEED), so a worker loads its
          # kernels: /livez ~8 s after start here; compiling them instead (another CPU model than the
          # image was built on) is ~41 s of CPU per worker. Up to 2 minutes.
          startupProbe:
            httpGet: {path: /livez, port: http}
            periodSeconds: 2
            timeoutSeconds: 2
            failureThreshold: 60
          # The event loop can stall ~1 s while a 1M-frame request is parsed or encoded
          # (bench/bench_memory.py): timeouts leave room for that.
          livenessProbe:
            httpGet: {path: /livez, port: http}
            periodSeconds: 10
            timeoutSeconds: 5
            failureThreshold: 3
          readinessProbe:
            httpGet: {path: /readyz, port: http}
            periodSeconds: 5
            timeoutSeconds: 3
            failureThreshold: 2
          lifecycle:
            preStop:
              # Keep serving while the endpoints controller and the proxies drop this pod; SIGTERM
              # follows, and uvicorn then drains what is in flight. The sleep action needs
              # Kubernetes 1.30+ (nothing is executed in the image, which need not have sleep).
              sleep:
                seconds: 10
          securityContext:
            allowPrivilegeEscalation: false
            privileged: false
            readOnlyRootFilesystem: true
            runAsNonRoot: true
            capabilities:
              drop: [ALL]
          volumeMounts:
            - {name: tmp, mountPath: /tmp}
            - {name: metrics, mountPath: /run/hns/metrics}
      volumes:
        # Uploads above 1 MiB are spooled to /tmp while a request is read (64 MiB at most each).
        - name: tmp
          emptyDir:
            sizeLimit: 1Gi
        # prometheus-client's multiprocess files (a few hundred kB per worker), wiped at start.
        - name: metrics
          emptyDir:
            medium: Memory
            sizeLimit: 64Mi
