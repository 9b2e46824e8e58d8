# The server as a Kubernetes Deployment and Service, its database on a
# PersistentVolumeClaim. Here: podman kube play deploy/kube.yaml (and podman
# kube down deploy/kube.yaml); on a cluster, kubectl apply -f with the image
# pushed to its registry.
#
# Tokens: with no auth file mounted at /etc/sonomap/auth, the server makes
# an admin token on first start, keeps it on the volume and prints it once
# (podman logs sonomap-server-pod-0-server, or kubectl logs). On a cluster,
# mount your token file from a Secret at /etc/sonomap (Debian 12's Podman
# 4.3 crashes on a Secret volume in kube play, so this file has none).
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: sonomap-data
spec:
  accessModes: [ReadWriteOnce]
  resources:
    requests:
      storage: 1Gi
---
apiVersion: apps/v1
kind: Deployment
metadata:
  name: sonomap-server
  labels: {app: sonomap-server}
spec:
  replicas: 1  # one server per database (it holds a lock on the file)
  strategy: {type: Recreate}
  selector:
    matchLabels: {app: sonomap-server}
  template:
    metadata:
      labels: {app: sonomap-server}
    spec:
      securityContext: {runAsUser: 10001, runAsNonRoot: true}
      containers:
        - name: server
          image: localhost/sonomap:latest
          ports:
            - containerPort: 8080
              hostPort: 8080
              hostIP: 127.0.0.1
          env:
            - {name: SONOMAP_LOG_FORMAT, value: json}
          volumeMounts:
            - {name: data, mountPath: /var/lib/sonomap}
          readinessProbe:
            httpGet: {path: /api/v1/health, port: 8080}
            periodSeconds: 5
          livenessProbe:
            httpGet: {path: /api/v1/health, port: 8080}
            periodSeconds: 10
      volumes:
        - name: data
          persistentVolumeClaim: {claimName: sonomap-data}
---
apiVersion: v1
kind: Service
metadata:
  name: sonomap-server
spec:
  selector: {app: sonomap-server}
  ports:
    - {port: 8080, targetPort: 8080}
