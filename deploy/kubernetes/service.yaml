# One stable address for every replica. Replicas share no state, so no session affinity.
apiVersion: v1
kind: Service
metadata:
  name: hns
  labels:
    app.kubernetes.io/name: hns
    app.kubernetes.io/component: api
spec:
  type: ClusterIP
  sessionAffinity: None
  selector:
    app.kubernetes.io/name: hns
    app.kubernetes.io/component: api
  ports:
    - name: http
      port: 80
      targetPort: http
      protocol: TCP
