# nginx in front, as in docker/compose.yaml: TLS, body limits, slow-client buffering, rate
# limits and routing by path (docker/nginx.conf, rendered into nginx-configmap.yaml with
# the Services as upstreams: kube-proxy spreads smiled-replica over the replica pods).
# The certificate is the TLS Secret smiled-tls (keys tls.crt and tls.key).
apiVersion: v1
kind: Service
metadata:
  name: smiled-nginx
  labels:
    app.kubernetes.io/name: smiled
    app.kubernetes.io/component: nginx
spec:
  type: LoadBalancer
  # Keeps client addresses for the per-address rate limit.
  externalTrafficPolicy: Local
  selector:
    app.kubernetes.io/name: smiled
    app.kubernetes.io/component: nginx
  ports:
    - name: https
      port: 443
      targetPort: https
    - name: http
      port: 80
      targetPort: http
---
apiVersion: apps/v1
kind: Deployment
metadata:
  name: smiled-nginx
  labels:
    app.kubernetes.io/name: smiled
    app.kubernetes.io/component: nginx
spec:
  replicas: 2
  selector:
    matchLabels:
      app.kubernetes.io/name: smiled
      app.kubernetes.io/component: nginx
  template:
    metadata:
      labels:
        app.kubernetes.io/name: smiled
        app.kubernetes.io/component: nginx
    spec:
      containers:
        - name: nginx
          image: nginx:1.26
          ports:
            - name: https
              containerPort: 443
            - name: http
              containerPort: 80
          readinessProbe:
            httpGet:
              path: /nginx-health
              port: http
            periodSeconds: 5
          livenessProbe:
            httpGet:
              path: /nginx-health
              port: http
            periodSeconds: 10
          resources:
            requests:
              cpu: 100m
              memory: 64Mi
            limits:
              memory: 256Mi
          volumeMounts:
            - name: conf
              mountPath: /etc/nginx/nginx.conf
              subPath: nginx.conf
              readOnly: true
            - name: certs
              mountPath: /etc/nginx/certs
              readOnly: true
      volumes:
        - name: conf
          configMap:
            name: smiled-nginx
        - name: certs
          secret:
            secretName: smiled-tls
