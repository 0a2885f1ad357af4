from fegran.cli import main

raise SystemExit(main())
