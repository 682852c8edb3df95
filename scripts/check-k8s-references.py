"""Cross-reference checks of rendered Kubernetes manifests that a schema cannot make and the
API server (or the kubelet) would only report at deploy time: every volume mount names a
volume of its pod, every ConfigMap and PersistentVolumeClaim a pod uses exists in the
rendering (or is named as external), every probe targets a port the container declares,
every Service selects a workload's pods on ports they expose, and a StatefulSet's governing
Service exists and is headless.

usage: check-k8s-references.py RENDERED.yaml [--external-claim NAME ...]
Prints one line per problem and exits 1 if there is any. Run by scripts/validate-deploy.sh.
"""

import argparse
import sys

import yaml

WORKLOADS = ("Deployment", "StatefulSet", "DaemonSet", "Job")


def pod_specs(docs):
    """(where, pod spec, pod labels) of every workload's template and every bare Pod."""
    for d in docs:
        name = f"{d['kind'].lower()}/{d['metadata']['name']}"
        if d["kind"] in WORKLOADS:
            template = d["spec"]["template"]
            yield name, template["spec"], template.get("metadata", {}).get("labels", {})
        elif d["kind"] == "Pod":
            yield name, d["spec"], d["metadata"].get("labels", {})


def container_ports(container):
    return {
        key: p for p in container.get("ports", []) for key in (p["containerPort"], p.get("name"))
    }


def check(docs, external_claims):
    problems = []
    names = {(d["kind"], d["metadata"]["name"]) for d in docs}
    claim_templates = {
        t["metadata"]["name"]
        for d in docs
        if d["kind"] == "StatefulSet"
        for t in d["spec"].get("volumeClaimTemplates", [])
    }
    pods = list(pod_specs(docs))
    for where, spec, _ in pods:
        volumes = {v["name"]: v for v in spec.get("volumes", [])}
        for v in volumes.values():
            cm = v.get("configMap", {}).get("name")
            if cm and ("ConfigMap", cm) not in names:
                problems.append(f"{where}: volume {v['name']} uses missing ConfigMap {cm}")
            claim = v.get("persistentVolumeClaim", {}).get("claimName")
            if (
                claim
                and ("PersistentVolumeClaim", claim) not in names
                and claim not in external_claims
            ):
                problems.append(f"{where}: volume {v['name']} uses unknown claim {claim}")
        for c in spec.get("initContainers", []) + spec.get("containers", []):
            for m in c.get("volumeMounts", []):
                if m["name"] not in volumes and m["name"] not in claim_templates:
                    problems.append(f"{where}: {c['name']} mounts undefined volume {m['name']}")
            ports = container_ports(c)
            for probe in ("startupProbe", "readinessProbe", "livenessProbe"):
                p = c.get(probe)
                if not p:
                    continue
                for handler in ("grpc", "httpGet", "tcpSocket"):
                    if handler in p and p[handler]["port"] not in ports:
                        problems.append(
                            f"{where}: {c['name']} {probe} targets undeclared port "
                            f"{p[handler]['port']}"
                        )
    for d in docs:
        if d["kind"] != "Service":
            continue
        selector = d["spec"].get("selector", {})
        selected = [
            (where, spec)
            for where, spec, labels in pods
            if selector and all(labels.get(k) == v for k, v in selector.items())
        ]
        svc = f"service/{d['metadata']['name']}"
        if not selected:
            problems.append(f"{svc}: selector {selector} matches no pod")
        for port in d["spec"].get("ports", []):
            target = port.get("targetPort", port["port"])
            for where, spec in selected:
                if not any(target in container_ports(c) for c in spec["containers"]):
                    problems.append(f"{svc}: port {port['port']} → {target} not exposed by {where}")
    for d in docs:
        if d["kind"] == "StatefulSet":
            gov = d["spec"].get("serviceName")
            svc = next(
                (s for s in docs if s["kind"] == "Service" and s["metadata"]["name"] == gov), None
            )
            if svc is None or svc["spec"].get("clusterIP") != "None":
                problems.append(
                    f"statefulset/{d['metadata']['name']}: governing service {gov} "
                    "missing or not headless"
                )
    return problems


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("rendered")
    parser.add_argument("--external-claim", action="append", default=[])
    args = parser.parse_args()
    with open(args.rendered) as f:
        docs = [d for d in yaml.safe_load_all(f) if d]
    problems = check(docs, set(args.external_claim))
    for p in problems:
        print(f"ERROR {args.rendered}: {p}")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
