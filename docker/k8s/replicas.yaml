# Stateless replicas (DESIGN §10, §14): no database, the primary's published snapshots;
# ready on /readyz (503 until the first snapshot arrived), scaled on CPU by the HPA.
apiVersion: v1
kind: Service
metadata:
  name: smiled-replica
  labels:
    app.kubernetes.io/name: smiled
    app.kubernetes.io/component: replica
spec:
  type: ClusterIP
  selector:
    app.kubernetes.io/name: smiled
    app.kubernetes.io/component: replica
  ports:
    - name: http
      port: 8080
      targetPort: http
---
apiVersion: apps/v1
kind: Deployment
metadata:
  name: smiled-replica
  labels:
    app.kubernetes.io/name: smiled
    app.kubernetes.io/component: replica
spec:
  # The HPA owns the count from here on (2 to 10).
  replicas: 2
  selector:
    matchLabels:
      app.kubernetes.io/name: smiled
      app.kubernetes.io/component: replica
  strategy:
    type: RollingUpdate
    rollingUpdate:
      maxUnavailable: 0
      maxSurge: 1
  template:
    metadata:
      labels:
        app.kubernetes.io/name: smiled
        app.kubernetes.io/component: replica
    spec:
      terminationGracePeriodSeconds: 20
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
      containers:
        - name: smiled
          image: smiled:latest
          imagePullPolicy: IfNotPresent
          args: ["serve", "--replica-of", "http://smiled-primary:8080", "--replica-poll", "5"]
          env:
            - name: SMILED_TOKENS
              valueFrom:
                secretKeyRef:
                  name: smiled-tokens
                  key: tokens
            # The replica's bearer token for the primary's internal routes.
            - name: SMILED_REPLICA_TOKEN
              valueFrom:
                secretKeyRef:
                  name: smiled-tokens
                  key: replica-token
                  optional: true
          ports:
            - name: http
              containerPort: 8080
          readinessProbe:
            httpGet:
              path: /readyz
              port: http
            periodSeconds: 5
            failureThreshold: 2
          livenessProbe:
            httpGet:
              path: /healthz
              port: http
            periodSeconds: 10
            timeoutSeconds: 3
            failureThreshold: 3
          resources:
            # The HPA's utilisation is relative to this request.
            requests:
              cpu: 500m
              memory: 128Mi
            limits:
              memory: 512Mi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: tmp
              mountPath: /tmp
      volumes:
        - name: tmp
          emptyDir: {}
---
apiVersion: autoscaling/v2
kind: HorizontalPodAutoscaler
metadata:
  name: smiled-replica
  labels:
    app.kubernetes.io/name: smiled
    app.kubernetes.io/component: replica
spec:
  scaleTargetRef:
    apiVersion: apps/v1
    kind: Deployment
    name: smiled-replica
  minReplicas: 2
  maxReplicas: 10
  metrics:
    - type: Resource
      resource:
        name: cpu
        target:
          type: Utilization
          averageUtilization: 70
---
apiVersion: policy/v1
kind: PodDisruptionBudget
metadata:
  name: smiled-replica
  labels:
    app.kubernetes.io/name: smiled
    app.kubernetes.io/component: replica
spec:
  minAvailable: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: smiled
      app.kubernetes.io/component: replica
