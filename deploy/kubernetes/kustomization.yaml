# kubectl apply -k deploy/kubernetes   (docs/deploy.md)
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
resources:
  - deployment.yaml
  - service.yaml
  - hpa.yaml
  - pdb.yaml
# The image: hns:<version>. From a registry: an overlay with images: [{name: hns, newName: ...}]
images:
  - name: hns
    newTag: 0.1.0
