# A Ray cluster for `mvdesc reconstruct` and the batch `mvdesc describe` (--executor ray), for the
# KubeRay operator (ray.io/v1). Image: deploy/kuberay/Dockerfile (mvdesc:cpu plus ray[default]).
# How to run a job on it: docs/cluster.md.
#
# Every pod mounts the same ReadWriteMany volume at /data: the workers read the clouds (and write a
# reconstruction's descriptor cache and pair records) at the paths the driver names.
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: mvdesc-data
  labels:
    app.kubernetes.io/name: mvdesc-ray
spec:
  accessModes: [ReadWriteMany]
  resources:
    requests:
      storage: 100Gi
---
apiVersion: ray.io/v1
kind: RayCluster
metadata:
  name: mvdesc-ray
  labels:
    app.kubernetes.io/name: mvdesc-ray
spec:
  rayVersion: "2.61.0"
  headGroupSpec:
    serviceType: ClusterIP
    rayStartParams:
      # the head runs the driver (the pose graph, the outputs) and takes no tasks: they go to the workers
      num-cpus: "0"
      dashboard-host: "0.0.0.0"
      # shared memory for Ray's object store (tasks move file paths and small arrays), within /dev/shm below
      object-store-memory: "500000000"
    template:
      metadata:
        labels:
          app.kubernetes.io/name: mvdesc-ray
      spec:
        securityContext:
          runAsNonRoot: true
          runAsUser: 10001
          fsGroup: 10001
        containers:
          - name: ray-head
            image: mvdesc:ray
            imagePullPolicy: IfNotPresent
            ports:
              - name: gcs-server
                containerPort: 6379
              - name: dashboard
                containerPort: 8265
              - name: client
                containerPort: 10001
            resources:
              requests:
                cpu: "2"
                memory: 6Gi
              limits:
                cpu: "2"
                memory: 8Gi
            securityContext:
              allowPrivilegeEscalation: false
            volumeMounts:
              - name: data
                mountPath: /data
              - name: dshm
                mountPath: /dev/shm
        volumes:
          - name: data
            persistentVolumeClaim:
              claimName: mvdesc-data
          - name: dshm
            emptyDir:
              medium: Memory
              sizeLimit: 1Gi
  workerGroupSpecs:
    - groupName: cpu
      replicas: 2
      minReplicas: 1
      maxReplicas: 16
      rayStartParams:
        # Ray's CPUs per pod = the container's CPU limit: one mvdesc worker per CPU (--threads 1)
        num-cpus: "2"
        object-store-memory: "500000000"
      template:
        metadata:
          labels:
            app.kubernetes.io/name: mvdesc-ray
        spec:
          securityContext:
            runAsNonRoot: true
            runAsUser: 10001
            fsGroup: 10001
          containers:
            - name: ray-worker
              image: mvdesc:ray
              imagePullPolicy: IfNotPresent
              resources:
                requests:
                  cpu: "2"
                  memory: 6Gi
                limits:
                  cpu: "2"
                  memory: 6Gi
              securityContext:
                allowPrivilegeEscalation: false
              volumeMounts:
                - name: data
                  mountPath: /data
                - name: dshm
                  mountPath: /dev/shm
          volumes:
            - name: data
              persistentVolumeClaim:
                claimName: mvdesc-data
            - name: dshm
              emptyDir:
                medium: Memory
                sizeLimit: 1Gi
