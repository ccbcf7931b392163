# The mvdesc image with Ray, for the pods of deploy/kuberay/raycluster.yaml. Build from the
# repository root, after the CPU image (Dockerfile):
#   podman build --format docker -t mvdesc:cpu .
#   podman build --format docker -f deploy/kuberay/Dockerfile -t mvdesc:ray .
# ray[default] (not the plain ray of the mvdesc[ray] extra): KubeRay's pods run `ray start` with the
# dashboard and its agent, which the probes and `ray job submit` talk to. The Ray version here is the
# cluster's (raycluster.yaml: rayVersion); every driver that joins the cluster must run the same.
ARG MVDESC_IMAGE=mvdesc:cpu
FROM ${MVDESC_IMAGE}
USER root
RUN PIP_NO_CACHE_DIR=1 PIP_DISABLE_PIP_VERSION_CHECK=1 /opt/venv/bin/pip install "ray[default]==2.61.0"
USER 10001
# the base image's check polls the HTTP service, which a Ray pod does not run; KubeRay probes Ray itself
HEALTHCHECK NONE
CMD ["ray", "--help"]
