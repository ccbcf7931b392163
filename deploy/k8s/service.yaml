apiVersion: v1
kind: Service
metadata:
  name: mvdesc
  labels:
    app.kubernetes.io/name: mvdesc
spec:
  type: ClusterIP
  selector:
    app.kubernetes.io/name: mvdesc
  ports:
    - name: http
      port: 80
      targetPort: http
