## rosdoc2 configuration (docs.ros.org's builder): the Sphinx project is docs/ (conf.py,
## index.rst), the Python API comes from sphinx-apidoc over tethernet_ros/.
## Build: rosdoc2 build --package-path . --output-directory OUT (test/test_docs.py).
type: 'rosdoc2 config'
version: 1
---
settings:
    generate_package_index: true
    always_run_doxygen: false
    always_run_sphinx_apidoc: false
    python_source: 'tethernet_ros'
builders:
    - sphinx: {
        name: 'tethernet_ros',
        sphinx_sourcedir: 'docs',
        output_dir: ''
    }
