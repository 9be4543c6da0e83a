# Voluntary disruptions (node drains, upgrades) take one pod at a time.
apiVersion: policy/v1
kind: PodDisruptionBudget
metadata:
  name: hns
  labels:
    app.kubernetes.io/name: hns
    app.kubernetes.io/component: api
spec:
  maxUnavailable: 1
  # A pod that is not ready (crash-looping) may be evicted, so it never blocks a drain.
  unhealthyPodEvictionPolicy: AlwaysAllow
  selector:
    matchLabels:
      app.kubernetes.io/name: hns
      app.kubernetes.io/component: api
