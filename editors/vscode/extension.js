// Starts `dsmc lsp` for .dsm files: diagnostics as you type, hover, go-to-definition,
// references, rename, completion, outline, semantic highlighting and formatting.
const vscode = require("vscode");
const { LanguageClient } = require("vscode-languageclient/node");

let client;

function activate(context) {
  const command = vscode.workspace.getConfiguration("dsm").get("server.path") || "dsmc";
  const server = { command, args: ["lsp"] };
  client = new LanguageClient(
    "dsm",
    "dsm language server",
    { run: server, debug: server },
    {
      // Untitled buffers too: the server resolves their imports in the workspace folder.
      documentSelector: [
        { scheme: "file", language: "dsm" },
        { scheme: "untitled", language: "dsm" },
      ],
    }
  );
  context.subscriptions.push({ dispose: () => client && client.stop() });
  return client.start();
}

function deactivate() {
  return client ? client.stop() : undefined;
}

module.exports = { activate, deactivate };
