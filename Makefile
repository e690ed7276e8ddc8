# The README's two commands call these targets; each one runs the idempotent set-up first.
.PHONY: setup demo test test-all assets

setup:
	bash scripts/setup.sh

demo: setup
	bash scripts/demo.sh

test: setup
	bash scripts/test.sh

test-all:
	VSGM_EXTRAS=dev,embed,lerobot,local-llm VSGM_BROWSER=1 bash scripts/setup.sh
	bash scripts/test.sh -m "slow or not slow"

assets: setup
	.venv/bin/vsgm-bench assets build
