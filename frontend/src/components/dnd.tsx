/**
 * Drag and drop for the ranking boards, on dnd-kit (mouse and touch).
 * Keyboard users get their own controls on each box (position buttons and
 * shortcut keys, see RankBox), which take one key press per move instead of
 * a pick-up / arrow / drop sequence.
 *
 * The drop target is the zone under the pointer when it is released. dnd-kit
 * itself only re-measures on moves after the drag has started, so a drag
 * that crosses the whole distance in one move (a quick flick, or a test
 * driver) would otherwise land back where it came from.
 */
import {
  type Announcements,
  DndContext,
  type DragEndEvent,
  DragOverlay,
  type DragStartEvent,
  MouseSensor,
  pointerWithin,
  rectIntersection,
  TouchSensor,
  type CollisionDetection,
  useDraggable,
  useDroppable,
  useSensor,
  useSensors,
} from "@dnd-kit/core";
import type {
  MouseEvent as ReactMouseEvent,
  ReactNode,
  TouchEvent as ReactTouchEvent,
} from "react";
import { useEffect, useRef, useState } from "react";

/** Elements inside a box that must stay clickable (small buttons) carry this attribute. */
export const NO_DRAG = "data-no-drag";

function startsOnControl(target: EventTarget | null): boolean {
  return target instanceof Element && target.closest(`[${NO_DRAG}]`) !== null;
}

class BoardMouseSensor extends MouseSensor {
  static override activators = [
    {
      eventName: "onMouseDown" as const,
      handler: ({ nativeEvent }: ReactMouseEvent): boolean =>
        nativeEvent.button === 0 && !startsOnControl(nativeEvent.target),
    },
  ];
}

class BoardTouchSensor extends TouchSensor {
  static override activators = [
    {
      eventName: "onTouchStart" as const,
      handler: ({ nativeEvent }: ReactTouchEvent): boolean =>
        nativeEvent.touches.length === 1 && !startsOnControl(nativeEvent.target),
    },
  ];
}

export const DROP_ZONE_ATTR = "data-drop-zone";

/** The zone under a viewport point, skipping the drag overlay (pointer-events: none). */
export function zoneAtPoint(x: number, y: number): string | null {
  for (const element of document.elementsFromPoint(x, y)) {
    const zone = element.closest(`[${DROP_ZONE_ATTR}]`);
    if (zone) return zone.getAttribute(DROP_ZONE_ATTR);
  }
  return null;
}

/** Last pointer position, kept by capture listeners so it is known before dnd-kit's handlers run. */
function usePointerTracker(): React.MutableRefObject<{ x: number; y: number } | null> {
  const last = useRef<{ x: number; y: number } | null>(null);
  useEffect(() => {
    const onPointer = (e: MouseEvent): void => {
      last.current = { x: e.clientX, y: e.clientY };
    };
    const onTouch = (e: TouchEvent): void => {
      const t = e.changedTouches[0];
      if (t) last.current = { x: t.clientX, y: t.clientY };
    };
    const opts = { capture: true, passive: true } as const;
    window.addEventListener("mousemove", onPointer, opts);
    window.addEventListener("mouseup", onPointer, opts);
    window.addEventListener("touchmove", onTouch, opts);
    window.addEventListener("touchend", onTouch, opts);
    return () => {
      window.removeEventListener("mousemove", onPointer, opts);
      window.removeEventListener("mouseup", onPointer, opts);
      window.removeEventListener("touchmove", onTouch, opts);
      window.removeEventListener("touchend", onTouch, opts);
    };
  }, []);
  return last;
}

/**
 * dnd-kit swallows every click for a moment after a drag (so that the drop
 * itself cannot click whatever is under the pointer). A deliberate click on
 * another button in that moment (a quick participant, a test driver pressing
 * Submit right after the last drop) would be lost; this notices a click that
 * never reached the page and replays it once, a little later. Clicks on the
 * box that was dragged are left alone: those are the drop's own.
 */
const REPLAY_WINDOW_MS = 1000;
const REPLAY_DELAY_MS = 25;
const MAX_REPLAYS = 10;

function useClickReplay(): { dragEnded: (box: Element | null) => void } {
  const ended = useRef<{ at: number; box: Element | null }>({ at: -Infinity, box: null });
  useEffect(() => {
    const delivered = new WeakSet<Event>();
    const replays = new WeakMap<Event, number>();
    const onWindowCapture = (e: MouseEvent): void => {
      if (!(e.target instanceof Element)) return;
      const button = e.target.closest("button");
      if (!button) return;
      const tries = replays.get(e) ?? 0;
      if (tries === 0) {
        const recent = performance.now() - ended.current.at < REPLAY_WINDOW_MS;
        if (!recent || ended.current.box?.contains(button)) return;
      }
      window.setTimeout(() => {
        if (delivered.has(e) || tries >= MAX_REPLAYS) return;
        if (button.disabled || !button.isConnected) return;
        const again = new MouseEvent("click", { bubbles: true, cancelable: true, view: window });
        replays.set(again, tries + 1);
        button.dispatchEvent(again);
      }, REPLAY_DELAY_MS);
    };
    // dnd-kit stops the click at the document, so reaching the body means it was delivered.
    const onBodyCapture = (e: MouseEvent): void => {
      delivered.add(e);
    };
    window.addEventListener("click", onWindowCapture, { capture: true });
    document.body.addEventListener("click", onBodyCapture, { capture: true });
    return () => {
      window.removeEventListener("click", onWindowCapture, { capture: true });
      document.body.removeEventListener("click", onBodyCapture, { capture: true });
    };
  }, []);
  return {
    dragEnded: (box) => {
      ended.current = { at: performance.now(), box };
    },
  };
}

const collision: CollisionDetection = (args) => {
  const within = pointerWithin(args);
  return within.length > 0 ? within : rectIntersection(args);
};

export interface DragBoardProps {
  children: ReactNode;
  /** An item was dropped on a zone (never called for a drop outside every zone). */
  onDrop: (itemId: string, zoneId: string) => void;
  itemLabel: (itemId: string) => string;
  zoneLabel: (zoneId: string) => string;
  renderOverlay: (itemId: string) => ReactNode;
}

export function DragBoard({
  children,
  onDrop,
  itemLabel,
  zoneLabel,
  renderOverlay,
}: DragBoardProps) {
  const [active, setActive] = useState<string | null>(null);
  const pointer = usePointerTracker();
  const replay = useClickReplay();
  const sensors = useSensors(
    // A few pixels of travel before a drag starts, so a click still plays the clip.
    useSensor(BoardMouseSensor, { activationConstraint: { distance: 4 } }),
    // Press and hold on touch screens, so a swipe over the boxes still scrolls.
    useSensor(BoardTouchSensor, { activationConstraint: { delay: 180, tolerance: 8 } }),
  );

  const announcements: Announcements = {
    onDragStart: ({ active: a }) => `Picked up ${itemLabel(String(a.id))}.`,
    onDragOver: ({ active: a, over }) =>
      over ? `${itemLabel(String(a.id))} is over ${zoneLabel(String(over.id))}.` : undefined,
    onDragEnd: ({ active: a, over }) =>
      over
        ? `${itemLabel(String(a.id))} was dropped on ${zoneLabel(String(over.id))}.`
        : `${itemLabel(String(a.id))} was dropped outside the board.`,
    onDragCancel: ({ active: a }) => `Moving ${itemLabel(String(a.id))} was cancelled.`,
  };

  const activeBox = (id: string): Element | null =>
    document.querySelector(`[data-drag-id="${CSS.escape(id)}"]`);

  const handleEnd = (event: DragEndEvent): void => {
    setActive(null);
    replay.dragEnded(activeBox(String(event.active.id)));
    const itemId = String(event.active.id);
    const at = pointer.current;
    const zone =
      (at ? zoneAtPoint(at.x, at.y) : null) ?? (event.over ? String(event.over.id) : null);
    if (zone) onDrop(itemId, zone);
  };

  return (
    <DndContext
      sensors={sensors}
      collisionDetection={collision}
      // Scroll only when the pointer is right at the window's edge: with the default (the outer
      // fifth), hovering over the ranking row low on the screen scrolls it away from under the
      // pointer just before the drop.
      autoScroll={{ threshold: { x: 0, y: 0.04 }, acceleration: 6 }}
      accessibility={{
        announcements,
        screenReaderInstructions: {
          draggable:
            "Press Enter to play this clip. Press a number key to put it in that position, 0 to take it out, F to make it your favorite.",
        },
      }}
      onDragStart={(e: DragStartEvent) => setActive(String(e.active.id))}
      onDragEnd={handleEnd}
      onDragCancel={(e) => {
        setActive(null);
        replay.dragEnded(activeBox(String(e.active.id)));
      }}
    >
      {children}
      <DragOverlay dropAnimation={null} className="drag-overlay">
        {active ? renderOverlay(active) : null}
      </DragOverlay>
    </DndContext>
  );
}

export function DropZone({
  id,
  className,
  children,
  testId,
  extra,
  label,
}: {
  id: string;
  className: string;
  children: ReactNode;
  testId?: string;
  extra?: Record<string, string | number>;
  label?: string;
}) {
  const { setNodeRef, isOver } = useDroppable({ id });
  return (
    <div
      ref={setNodeRef}
      className={`${className}${isOver ? " is-over" : ""}`}
      {...{ [DROP_ZONE_ATTR]: id }}
      data-testid={testId}
      aria-label={label}
      role={label ? "group" : undefined}
      {...extra}
    >
      {children}
    </div>
  );
}

/** Wires a box to the drag system; the caller renders the box and spreads what this returns. */
export function useDragBox(id: string, disabled: boolean) {
  const { setNodeRef, listeners, isDragging } = useDraggable({ id, disabled });
  return { ref: setNodeRef, listeners: listeners ?? {}, isDragging, dragId: id };
}
