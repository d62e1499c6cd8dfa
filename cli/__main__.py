from prehension.cli import main

raise SystemExit(main())
