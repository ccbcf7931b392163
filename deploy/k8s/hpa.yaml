apiVersion: autoscaling/v2
kind: HorizontalPodAutoscaler
metadata:
  name: mvdesc
spec:
  scaleTargetRef:
    apiVersion: apps/v1
    kind: Deployment
    name: mvdesc
  minReplicas: 2
  maxReplicas: 10
  metrics:
    - type: Resource
      resource:
        name: cpu
        target:
          type: Utilization
          averageUtilization: 70
  behavior:
    scaleDown:
      stabilizationWindowSeconds: 300
